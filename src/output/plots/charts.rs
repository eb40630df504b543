//! Line plots, scatter plots and cluster projections.

use std::ops::Range;
use std::path::Path;

use plotters::prelude::*;

use super::{COLOURS, PlotError, Series, axes, legend, padded_range, render, text};

/// Nominal stress–strain curves, with shear axis labels when `shear`.
pub fn stress_strain_plot(
    path: &Path,
    title: &str,
    shear: bool,
    series: &[Series],
) -> Result<(), PlotError> {
    let (x, y) = if shear {
        ("nominal shear strain", "nominal shear stress (MPa)")
    } else {
        ("nominal strain", "nominal stress (MPa)")
    };
    line_plot(path, title, x, y, series)
}

pub fn line_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), PlotError> {
    line_plot_with_band(path, title, (x_label, y_label), series, None)
}

/// A shaded band between two curves on the same abscissae, drawn under a line plot's lines
/// (e.g. the envelope of a set of reference runs).
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    pub label: String,
    /// (x, lower, upper).
    pub points: Vec<(f64, f64, f64)>,
}

/// [`line_plot`] over a shaded `band`.
pub fn line_plot_with_band(
    path: &Path,
    title: &str,
    (x_label, y_label): (&str, &str),
    series: &[Series],
    band: Option<&Band>,
) -> Result<(), PlotError> {
    let band_points: Vec<(f64, f64, f64)> = band
        .map(|b| {
            b.points
                .iter()
                .copied()
                .filter(|(x, lo, hi)| x.is_finite() && lo.is_finite() && hi.is_finite())
                .collect()
        })
        .unwrap_or_default();
    let finite = || {
        series
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .chain(
                band_points
                    .iter()
                    .flat_map(|&(x, lo, hi)| [(x, lo), (x, hi)]),
            )
            .filter(|(x, y)| x.is_finite() && y.is_finite())
    };
    let x_range = padded_range(finite().map(|p| p.0));
    let y_range = padded_range(finite().map(|p| p.1));
    render(path, (1000, 700), |root| {
        let mut chart = axes(root, title, (x_label, y_label), &x_range, &y_range)?;
        if let (Some(b), true) = (band, band_points.len() > 1) {
            let outline: Vec<(f64, f64)> = band_points
                .iter()
                .map(|&(x, _, hi)| (x, hi))
                .chain(band_points.iter().rev().map(|&(x, lo, _)| (x, lo)))
                .collect();
            let shade = RGBColor(190, 190, 190).mix(0.6);
            chart
                .draw_series(std::iter::once(Polygon::new(outline, shade.filled())))
                .map_err(text)?
                .label(b.label.as_str())
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 24, y + 5)], shade.filled())
                });
        }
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
        if series.len() + usize::from(band.is_some()) > 1 {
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
pub(super) enum Marker {
    Circle,
    Triangle,
    Cross,
}

/// Colour index and shape of the `i`-th scatter point: the ten colours as filled circles,
/// then as triangles, then as crosses, so that up to 30 points are told apart.
pub(super) fn marker_of(i: usize) -> (usize, Marker) {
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
