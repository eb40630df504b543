//! PNG plots: line plots (stress–strain curves) and maps of an element field in the X–Z
//! plane (averaged through the Y thickness), drawn with plotters' bitmap backend.
//!
//! Text uses the DejaVu Sans font embedded in the binary (`assets/fonts`, free licence in
//! `LICENSE-DejaVu.txt`), registered once as plotters' `sans-serif`, so no system fonts
//! are needed. Each PNG is drawn to a temporary file beside the target and renamed, so a
//! failed plot leaves any previous one intact.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};
use thiserror::Error;

/// DejaVu Sans (Bitstream Vera licence, see `assets/fonts/LICENSE-DejaVu.txt`).
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// The family name the font is registered under; plotters' default for text.
const FAMILY: &str = "sans-serif";

/// Errors drawing a plot; each names the file.
#[derive(Debug, Error)]
pub enum PlotError {
    #[error("{path}: cannot draw the plot: {message}")]
    Draw { path: String, message: String },
    #[error("{path}: nothing to plot: {message}")]
    Invalid { path: String, message: String },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// One curve of a line plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// Line colours, in order (Tableau 10).
const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// A 1000 × 700 line plot of `series` with labelled axes, a grid and, for more than one
/// series, a legend. Ranges cover all finite points with a margin; empty or constant data
/// get a unit or relative range instead.
pub fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), PlotError> {
    let finite = || {
        series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|(x, y)| x.is_finite() && y.is_finite())
    };
    let x_range = padded_range(finite().map(|p| p.0));
    let y_range = padded_range(finite().map(|p| p.1));
    render(path, (1000, 700), |root| {
        let mut chart = axes(root, title, (x_label, y_label), &x_range, &y_range)?;
        for (i, s) in series.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            let points: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect();
            // A line through one repeated point is invisible: mark it.
            if points.windows(2).all(|w| w[0] == w[1]) {
                chart
                    .draw_series(points.iter().map(|&p| Circle::new(p, 4, colour.filled())))
                    .map_err(text)?;
            }
            chart
                .draw_series(LineSeries::new(points, colour.stroke_width(2)))
                .map_err(text)?
                .label(s.label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(2))
                });
        }
        if series.len() > 1 {
            legend(&mut chart, 16, SeriesLabelPosition::UpperLeft)?;
        }
        Ok(())
    })
}

/// A labelled point of a scatter plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Labelled {
    pub label: String,
    pub x: f64,
    pub y: f64,
}

/// A 1000 × 700 scatter plot of labelled points (each in its own colour, in the legend),
/// with an optional labelled horizontal reference line (e.g. a noise floor).
pub fn scatter_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[Labelled],
    reference: Option<(&str, f64)>,
) -> Result<(), PlotError> {
    let finite: Vec<&Labelled> = points
        .iter()
        .filter(|p| p.x.is_finite() && p.y.is_finite())
        .collect();
    let x_range = padded_range(finite.iter().map(|p| p.x));
    let y_range = padded_range(
        finite
            .iter()
            .map(|p| p.y)
            .chain(reference.map(|r| r.1).filter(|y| y.is_finite()))
            .chain(std::iter::once(0.0)),
    );
    // Headroom above the highest point for the legend (upper right), so that it never hides
    // a point: about 26 px a row of the ≈ 580 px plot area.
    let rows = finite.len() + usize::from(reference.is_some_and(|r| r.1.is_finite()));
    let legend_fraction = ((26 * rows + 24) as f64 / 580.0).min(0.6);
    let y_range =
        y_range.start..y_range.start + (y_range.end - y_range.start) / (1.0 - legend_fraction);
    render(path, (1000, 700), |root| {
        let mut chart = axes(root, title, (x_label, y_label), &x_range, &y_range)?;
        if let Some((label, y)) = reference.filter(|r| r.1.is_finite()) {
            let grey = RGBColor(90, 90, 90);
            chart
                .draw_series(LineSeries::new(
                    vec![(x_range.start, y), (x_range.end, y)],
                    grey.stroke_width(2),
                ))
                .map_err(text)?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], grey.stroke_width(2))
                });
        }
        for (i, p) in finite.iter().enumerate() {
            let (c, shape) = marker_of(i);
            let colour = COLOURS[c];
            let at = (p.x, p.y);
            match shape {
                Marker::Circle => chart
                    .draw_series(std::iter::once(Circle::new(at, 7, colour.filled())))
                    .map_err(text)?
                    .label(p.label.as_str())
                    .legend(move |(x, y)| Circle::new((x + 12, y), 6, colour.filled())),
                Marker::Triangle => chart
                    .draw_series(std::iter::once(TriangleMarker::new(at, 9, colour.filled())))
                    .map_err(text)?
                    .label(p.label.as_str())
                    .legend(move |(x, y)| TriangleMarker::new((x + 12, y), 8, colour.filled())),
                Marker::Cross => chart
                    .draw_series(std::iter::once(Cross::new(at, 7, colour.stroke_width(3))))
                    .map_err(text)?
                    .label(p.label.as_str())
                    .legend(move |(x, y)| Cross::new((x + 12, y), 6, colour.stroke_width(3))),
            };
        }
        legend(&mut chart, 16, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

/// Shapes of scatter-plot markers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Marker {
    Circle,
    Triangle,
    Cross,
}

/// Colour index and shape of the `i`-th scatter point: the ten colours as filled circles,
/// then as triangles, then as crosses, so that up to 30 points are told apart.
fn marker_of(i: usize) -> (usize, Marker) {
    let shape = match (i / COLOURS.len()) % 3 {
        0 => Marker::Circle,
        1 => Marker::Triangle,
        _ => Marker::Cross,
    };
    (i % COLOURS.len(), shape)
}

/// Colours of atom clusters, in the paper's order (Fig. 1): blue, green, yellow, orange,
/// pink, purple, red, silver; then the Tableau colours.
pub const CLUSTER_NAMES: [&str; 8] = [
    "blue", "green", "yellow", "orange", "pink", "purple", "red", "silver",
];
const CLUSTER_COLOURS: [RGBColor; 8] = [
    RGBColor(31, 90, 220),
    RGBColor(40, 160, 60),
    RGBColor(235, 200, 20),
    RGBColor(250, 130, 20),
    RGBColor(240, 130, 190),
    RGBColor(130, 60, 170),
    RGBColor(210, 30, 35),
    RGBColor(160, 160, 165),
];

/// The colour of cluster `c`.
pub fn cluster_colour(c: usize) -> RGBColor {
    if c < CLUSTER_COLOURS.len() {
        CLUSTER_COLOURS[c]
    } else {
        COLOURS[(c - CLUSTER_COLOURS.len()) % COLOURS.len()]
    }
}

/// An 800 × 800 projection of atoms `(x, y, cluster)` with equal axis scales, each cluster in
/// its colour (legend: "cluster N (colour)"), and an optional closed outline (the cell's
/// projected edges) drawn in grey.
pub fn cluster_projection(
    path: &Path,
    title: &str,
    (x_label, y_label): (&str, &str),
    atoms: &[(f64, f64, usize)],
    outline: &[Vec<(f64, f64)>],
) -> Result<(), PlotError> {
    let finite: Vec<&(f64, f64, usize)> = atoms
        .iter()
        .filter(|a| a.0.is_finite() && a.1.is_finite())
        .collect();
    if finite.is_empty() {
        return Err(PlotError::Invalid {
            path: path.display().to_string(),
            message: "no finite atom positions".into(),
        });
    }
    let xs = || {
        finite
            .iter()
            .map(|a| a.0)
            .chain(outline.iter().flatten().map(|p| p.0))
    };
    let ys = || {
        finite
            .iter()
            .map(|a| a.1)
            .chain(outline.iter().flatten().map(|p| p.1))
    };
    let (x, y) = (padded_range(xs()), padded_range(ys()));
    // Equal scales: widen the shorter range about its centre.
    let half = 0.5 * (x.end - x.start).max(y.end - y.start);
    let centre = |r: &Range<f64>| 0.5 * (r.start + r.end);
    let x_range = centre(&x) - half..centre(&x) + half;
    let y_range = centre(&y) - half..centre(&y) + half;
    let clusters = finite.iter().map(|a| a.2).max().unwrap_or(0) + 1;
    render(path, (800, 860), |root| {
        let mut chart = axes(root, title, (x_label, y_label), &x_range, &y_range)?;
        let grey = RGBColor(120, 120, 120);
        for line in outline {
            chart
                .draw_series(LineSeries::new(line.iter().copied(), grey.stroke_width(1)))
                .map_err(text)?;
        }
        for c in 0..clusters {
            let colour = cluster_colour(c);
            let name = CLUSTER_NAMES.get(c).copied().unwrap_or("extra");
            chart
                .draw_series(
                    finite
                        .iter()
                        .filter(|a| a.2 == c)
                        .map(|a| Circle::new((a.0, a.1), 5, colour.filled())),
                )
                .map_err(text)?
                .label(format!("cluster {} ({name})", c + 1))
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, colour.filled()));
        }
        legend(&mut chart, 14, SeriesLabelPosition::UpperRight)?;
        Ok(())
    })
}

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
fn pixel_span(a: f64, b: f64, n: usize) -> Range<usize> {
    let first = (a - 0.5).ceil().max(0.0);
    let last = (b - 0.5).floor().min(n as f64 - 1.0);
    if !(first <= last) {
        return 0..0;
    }
    first as usize..last as usize + 1
}

/// Convex hull of up to four points, counter-clockwise, without collinear points (Andrew's
/// monotone chain).
fn convex_hull(points: [(f64, f64); 4]) -> Vec<(f64, f64)> {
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
fn inside_convex(hull: &[(f64, f64)], q: (f64, f64)) -> bool {
    (0..hull.len()).all(|i| cross(hull[i], hull[(i + 1) % hull.len()], q) >= 0.0)
}

/// The colour bar: a vertical viridis strip over `range` with its axis and label, in
/// `area`, as tall as the map's plotting area beside it.
fn colour_bar(
    area: &DrawingArea<BitMapBackend, Shift>,
    label: &str,
    range: Range<f64>,
) -> Result<(), String> {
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
fn viridis(t: f64) -> RGBColor {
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

/// The values' range widened by 5 % on each side; see [`padded_range_exact`] for empty and
/// constant data.
fn padded_range(values: impl Iterator<Item = f64>) -> Range<f64> {
    let r = padded_range_exact(values);
    let pad = 0.05 * (r.end - r.start);
    r.start - pad..r.end + pad
}

/// The values' min..max; `0..1` when there are none, and a range around the value (±5 % of
/// it, or ±1 for zero) when they are all equal.
fn padded_range_exact(values: impl Iterator<Item = f64>) -> Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !(lo <= hi) {
        return 0.0..1.0;
    }
    if hi - lo > 1e-12 * lo.abs().max(hi.abs()) && (hi - lo).is_finite() {
        return lo..hi;
    }
    let half = if lo == 0.0 { 1.0 } else { 0.05 * lo.abs() };
    lo - half..hi + half
}

/// Draws with `draw` on a `size` bitmap written to a temporary file beside `path`, then
/// renames it to `path`.
fn render(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> Result<(), String>,
) -> Result<(), PlotError> {
    let name = path.display().to_string();
    let draw_error = |message: String| PlotError::Draw {
        path: name.clone(),
        message,
    };
    register_embedded_font().map_err(&draw_error)?;
    let tmp = temporary_path(path);
    if let Some(dir) = tmp.parent() {
        std::fs::create_dir_all(dir).map_err(|source| PlotError::Io {
            path: name.clone(),
            source,
        })?;
    }
    let result = (|| {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(text)?;
        draw(&root)?;
        root.present().map_err(text)
    })();
    let result = result.map_err(&draw_error).and_then(|()| {
        std::fs::rename(&tmp, path).map_err(|source| PlotError::Io {
            path: name.clone(),
            source,
        })
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// `dir/.name.<pid>.tmp.png`: the encoder picks the format from the extension.
fn temporary_path(path: &Path) -> PathBuf {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "plot".into());
    dir.join(format!(".{name}.{}.tmp.png", std::process::id()))
}

/// Registers the embedded font as `sans-serif` (once per process).
fn register_embedded_font() -> Result<(), String> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err("the embedded DejaVu Sans font could not be loaded".into())
    }
}

/// The 2-D chart of the line and scatter plots: caption, labelled axes and grid.
fn axes<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    title: &str,
    (x_label, y_label): (&str, &str),
    x_range: &Range<f64>,
    y_range: &Range<f64>,
) -> Result<
    ChartContext<
        'a,
        BitMapBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    String,
> {
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FAMILY, 26))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(90)
        .build_cartesian_2d(x_range.clone(), y_range.clone())
        .map_err(text)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 20))
        .draw()
        .map_err(text)?;
    Ok(chart)
}

/// The legend box of the line, scatter and projection plots.
fn legend<'a, 'b: 'a>(
    chart: &mut ChartContext<
        'a,
        BitMapBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    font_size: u32,
    position: SeriesLabelPosition,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .label_font((FAMILY, font_size))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(text)
}

/// Any displayable drawing error as text.
fn text(e: impl std::fmt::Display) -> String {
    e.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png_size(path: &Path) -> u64 {
        let bytes = std::fs::read(path).expect("png exists");
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
        bytes.len() as u64
    }

    #[test]
    fn scatter_plots_tell_apart_up_to_thirty_points() {
        let markers: std::collections::HashSet<_> = (0..30).map(marker_of).collect();
        assert_eq!(markers.len(), 30);
        let dir = tempfile::tempdir().expect("temp dir");
        let points: Vec<Labelled> = (0..25)
            .map(|i| Labelled {
                label: format!("variant {i}"),
                x: 10.0 + i as f64,
                y: (i as f64 * 0.7).sin().abs() * 5.0,
            })
            .collect();
        let path = dir.path().join("pareto.png");
        scatter_plot(
            &path,
            "25 variants",
            "wall (s)",
            "error (%)",
            &points,
            Some(("floor", 1.0)),
        )
        .expect("plot");
        assert!(png_size(&path) > 10_000);
    }

    #[test]
    fn line_plots_including_degenerate_ones() {
        let dir = tempfile::tempdir().expect("temp dir");
        let a = Series {
            label: "sin".into(),
            points: (0..100)
                .map(|i| (i as f64 * 0.01, (i as f64 * 0.1).sin()))
                .collect(),
        };
        let b = Series {
            label: "cos".into(),
            points: (0..100)
                .map(|i| (i as f64 * 0.01, (i as f64 * 0.1).cos()))
                .collect(),
        };
        let path = dir.path().join("two.png");
        line_plot(&path, "two curves", "strain", "stress (MPa)", &[a, b]).expect("plot");
        assert!(png_size(&path) > 10_000);
        let flat = Series {
            label: "flat".into(),
            points: vec![(1.0, 2.0); 5],
        };
        let zero = Series {
            label: "zero".into(),
            points: vec![(0.0, 0.0), (0.0, f64::NAN)],
        };
        let empty = Series {
            label: "empty".into(),
            points: vec![],
        };
        for (i, s) in [vec![flat], vec![zero], vec![empty], vec![]]
            .iter()
            .enumerate()
        {
            let path = dir.path().join(format!("degenerate{i}.png"));
            line_plot(&path, "degenerate", "x", "y", s).expect("degenerate plot");
            assert!(png_size(&path) > 1_000);
        }
    }

    #[test]
    fn field_map_of_a_notched_bar() {
        let dir = tempfile::tempdir().expect("temp dir");
        let mesh = crate::fe::generate::NotchedBar::paper(20, 1, 8)
            .mesh()
            .expect("mesh");
        let values: Vec<f64> = (0..mesh.element_count())
            .map(|e| {
                let c = mesh.tets[e]
                    .iter()
                    .map(|&n| mesh.nodes[n as usize])
                    .sum::<Vector3<f64>>()
                    / 4.0;
                c.x * 1e3 + c.z * 1e3
            })
            .collect();
        let path = dir.path().join("maps").join("map.png");
        field_map_xz(
            &path,
            "x + z",
            "x + z (mm)",
            &mesh.nodes,
            &mesh.tets,
            &values,
            None,
        )
        .expect("map");
        assert!(png_size(&path) > 20_000);
        let constant = vec![0.5; mesh.element_count()];
        let path = dir.path().join("constant.png");
        field_map_xz(
            &path,
            "constant",
            "c",
            &mesh.nodes,
            &mesh.tets,
            &constant,
            Some((0.0, 1.0)),
        )
        .expect("map");
        assert!(png_size(&path) > 5_000);
        // Bad input is an error naming the file, not a panic.
        let err = field_map_xz(&path, "t", "c", &mesh.nodes, &mesh.tets, &values[1..], None)
            .expect_err("length mismatch");
        assert!(err.to_string().contains("constant.png"));
    }

    #[test]
    fn hull_and_raster_helpers() {
        let hull = convex_hull([(0.0, 0.0), (1.0, 0.0), (0.2, 0.2), (0.0, 1.0)]);
        assert_eq!(hull.len(), 3);
        assert!(inside_convex(&hull, (0.2, 0.2)));
        assert!(!inside_convex(&hull, (0.8, 0.8)));
        assert_eq!(
            convex_hull([(0.0, 0.0), (1.0, 1.0), (2.0, 2.0), (1.0, 1.0)]).len(),
            2
        );
        assert_eq!(pixel_span(0.2, 2.7, 10), 0..3);
        assert_eq!(pixel_span(-5.0, -1.0, 10), 0..0);
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(viridis(f64::NAN), RGBColor(68, 1, 84));
        assert_eq!(padded_range_exact([3.0, 3.0].into_iter()), 2.85..3.15);
    }
}
